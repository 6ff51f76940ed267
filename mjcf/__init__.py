"""The rig's MJCF files, shipped inside the package as ``hmt_mj.mjcf``."""
