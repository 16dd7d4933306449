"""The experiments of the paper's §V, re-run on the bench (``rov-hil experiment NAME``)."""
