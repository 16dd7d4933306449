"""The example configurations shipped with rovd (installed as ``rovd.examples``): the JHUROV of the
paper's tables (``jhurov.toml``), the bench (``hil.toml``) and the CAN frames (``jhurov.dbc``).

Data files only: ``rovd.config.example(name)`` gives a file's path.
"""

__all__: list[str] = []
