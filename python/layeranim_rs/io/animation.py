"""Animation export by file suffix: one call for every animated format.

``save_animation(path, mesh, frames)`` (like ``save_mesh``) picks the writer from the
suffix, in :mod:`layeranim_rs.io.registry`:

- ``.glb``            glTF binary, morph-target animation (:mod:`.gltf_export`)
- ``.pc2``            PC2 point cache + rest-pose ``.obj`` beside it (:mod:`.obj_sequence`)
- ``.usda`` ``.usdc`` ``.usd``   USD time-sampled points (:mod:`.usd_export`, needs usd-core)
- a folder (existing, or a path ending in ``/``)   an OBJ sequence

Options not understood by the chosen writer are an error (TypeError).
"""

from layeranim_rs.io.registry import animation_formats, save_animation

__all__ = ["animation_formats", "save_animation"]
