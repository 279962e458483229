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

def simulate_scan(
    mesh: TriMesh,
    sweeps: int = 24,
    stripes_per_sweep: int = 120,
    points_per_stripe: int = 256,
    standoff: float | None = None,
    fov_deg: float | None = None,
    baseline: float | None = None,
    range_noise: float = 0.0,
    position_noise: float = 0.0,
    orientation_noise: float = 0.0,
    max_incidence_deg: float = 80.0,
    dropout: float = 0.0,
    wobble: float = 0.05,
    stripe_rate_hz: float = 100.0,
    seed: int = 0,
) -> dict[str, Any]: ...
def stitch_stripes(
    positions: npt.NDArray[Any],
    quaternions: npt.NDArray[Any],
    offsets: npt.NDArray[Any],
    points: npt.NDArray[Any],
    valid: npt.NDArray[Any],
    max_edge_factor: float = 3.0,
    resolution: float | None = None,
) -> tuple[TriMesh, npt.NDArray[np.uint32], float, float]: ...
def stripes_to_world(
    positions: npt.NDArray[Any],
    quaternions: npt.NDArray[Any],
    offsets: npt.NDArray[Any],
    points: npt.NDArray[Any],
) -> npt.NDArray[np.float32]: ...
def fit_sphere(points: npt.NDArray[Any], radius: float | None = None) -> dict[str, Any]: ...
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
