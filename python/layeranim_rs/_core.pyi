# Hand-written stubs of the compiled core, checked by `mypy.stubtest` (make lint).
from os import PathLike
from typing import Any, final

import numpy as np
import numpy.typing as npt

__version__: str

class LayeranimError(Exception): ...
class InvalidInputError(LayeranimError): ...
class FormatError(LayeranimError): ...

_F32 = npt.NDArray[np.float32]
_U32 = npt.NDArray[np.uint32]

@final
class TriMesh:
    def __new__(
        cls,
        vertices: npt.NDArray[Any],
        faces: npt.NDArray[Any],
        uvs: npt.NDArray[Any] | None = None,
        uv_faces: npt.NDArray[Any] | None = None,
        face_groups: npt.NDArray[Any] | None = None,
        group_names: list[str] | None = None,
        attributes: dict[str, npt.NDArray[Any]] | None = None,
        material_library: str | None = None,
        material_name: str | None = None,
        texture: str | None = None,
    ) -> TriMesh: ...
    @property
    def vertices(self) -> _F32: ...
    @property
    def faces(self) -> _U32: ...
    @property
    def uvs(self) -> _F32 | None: ...
    @property
    def uv_faces(self) -> _U32 | None: ...
    @property
    def face_groups(self) -> _U32 | None: ...
    @property
    def group_names(self) -> list[str]: ...
    @property
    def attributes(self) -> dict[str, npt.NDArray[Any]]: ...
    @property
    def material_library(self) -> str | None: ...
    @property
    def material_name(self) -> str | None: ...
    @property
    def texture(self) -> str | None: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_faces(self) -> int: ...
    @property
    def degenerate_faces(self) -> int: ...
    def bounds(self) -> tuple[_F32, _F32]: ...
    def diagonal(self) -> float: ...
    def area(self) -> float: ...
    def signed_volume(self) -> float: ...
    def vertex_normals(self) -> _F32: ...
    def face_normals(self) -> _F32: ...
    def topology(self) -> dict[str, Any]: ...
    def select_group(self, name: str) -> TriMesh: ...
    def select_faces(self, faces: npt.NDArray[Any]) -> TriMesh: ...
    def with_vertices(self, vertices: npt.NDArray[Any]) -> TriMesh: ...
    def __eq__(self, value: object, /) -> bool: ...

def triangulate_range_grid(
    points: npt.NDArray[Any],
    grid: npt.NDArray[np.int64],
    cols: int,
    rows: int,
    max_edge_factor: float = 3.0,
    view: tuple[float, float, float] | list[float] = ...,
) -> tuple[_U32, float, float]: ...

@final
class AabbTree:
    def __new__(cls, mesh: TriMesh) -> AabbTree: ...
    def __len__(self) -> int: ...
    def closest_points(
        self, points: npt.NDArray[Any]
    ) -> tuple[_U32, npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
    def ray_cast(
        self, origins: npt.NDArray[Any], directions: npt.NDArray[Any], t_max: float = ...
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...

def sample_capsules(
    a: npt.NDArray[Any],
    b: npt.NDArray[Any],
    radii: npt.NDArray[Any],
    origin: tuple[float, float, float] | list[float],
    spacing: float,
    dims: tuple[int, int, int] | list[int],
    blend: float = 0.0,
    relief: tuple[float, float] | None = None,
) -> npt.NDArray[np.float32]: ...
def obj_load(path: str | PathLike[str]) -> tuple[TriMesh, list[str]]: ...
def obj_dumps(
    mesh: TriMesh, mtl_name: str | None = None, texture: str | None = None
) -> tuple[str, str | None]: ...
def polygonise(
    field: npt.NDArray[np.float32],
    origin: tuple[float, float, float] | list[float],
    spacing: float,
) -> TriMesh: ...
def render(
    mesh: TriMesh,
    width: int = 512,
    height: int = 512,
    view: str | tuple[float, float] | None = None,
    projection: str = "orthographic",
    fov: float = 35.0,
    bounds: tuple[Any, Any] | None = None,
    margin: float = 0.05,
    vertices: npt.NDArray[Any] | None = None,
    normals: npt.NDArray[Any] | None = None,
    background: tuple[int, int, int, int] = ...,
    shading: str = "smooth",
    base_color: tuple[int, int, int] = ...,
    vertex_colors: npt.NDArray[np.uint8] | None = None,
    face_colors: npt.NDArray[np.uint8] | None = None,
    texture: npt.NDArray[np.uint8] | None = None,
    points: npt.NDArray[Any] | None = None,
    segments: npt.NDArray[Any] | None = None,
    line_color: tuple[int, int, int, int] = ...,
    point_color: tuple[int, int, int, int] = ...,
    line_width: float = 2.5,
    point_radius: float = 4.5,
    overlay_on_top: bool = True,
    supersample: int = 2,
    ambient: float = 0.3,
    diffuse: float = 0.75,
    light: tuple[float, float, float] = ...,
) -> npt.NDArray[np.uint8]: ...
def fit_camera(
    lo: Any,
    hi: Any,
    width: int,
    height: int,
    view: str | tuple[float, float] | None = None,
    projection: str = "orthographic",
    fov: float = 35.0,
    margin: float = 0.05,
) -> dict[str, Any]: ...
