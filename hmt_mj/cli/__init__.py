"""The ``hmt-mj`` command line (layer 11, the top): wires the layers below to arguments.

:mod:`.main` builds the parser and dispatches; :mod:`.output` prints tables and JSON (every
command's printing goes through it); one module per command family. A new command goes here.
"""
