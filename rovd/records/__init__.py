"""The per-tick record and its formats, shared by the run log (``rovd.runtime``) and the live view
(``rovd.ops``): the record (``tick``), its CSV row (``csvrow``) and its topics (``topics``)."""
