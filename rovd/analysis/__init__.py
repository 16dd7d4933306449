"""Offline work: the simulator of §III-G (``sim``), run-log reports with the paper's norms
(``report``) and figures (``plots``)."""
