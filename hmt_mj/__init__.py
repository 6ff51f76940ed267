"""hmt-mj: a MuJoCo simulator and control workbench for tractor hydro-mechanical transmissions."""

__version__ = "0.1.0"
