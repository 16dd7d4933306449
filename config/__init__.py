"""The example configurations shipped with rovd (installed as ``rovd.examples``): the JHUROV of the
paper's tables (``jhurov.toml``), its bench (``hil.toml``) and CAN frames (``jhurov.dbc``); the
BlueROV2 Heavy (``bluerov2-heavy.toml``) and its bench (``hil-bluerov2-heavy.toml``).

Data files only: ``rovd.config.example(name)`` gives a file's path.
"""

__all__: list[str] = []
