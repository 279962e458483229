"""Skeleton files: the readers and writers are chosen in :mod:`layeranim_rs.io.registry`
(``.json`` layeranim skeleton, ``.bvh`` hierarchy, ``.gltf``/``.glb`` first skin,
``.mhskel`` MakeHuman). This module keeps the old import path."""

from layeranim_rs.io.registry import SKELETON_FORMATS, load_skeleton, save_skeleton

__all__ = ["SKELETON_FORMATS", "load_skeleton", "save_skeleton"]
