"""The fault campaign (``rov-hil faults``): the real daemon on the bench, one fault at a time.

``benchproc``: the bench with faults injected while it runs; ``canbus``: a rogue node's frames;
``session``: the two processes and what is read of them; ``cases``: the faults and what each
must end in; ``measure``: the row of the table per case; ``campaign``: the run and the CLI.
"""
