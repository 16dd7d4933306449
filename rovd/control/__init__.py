"""Control (paper §II-§III): the per-DOF vehicle model, the six tracking laws, the references,
thrust allocation and ``ControlCore``, the decisions of one tick. Pure computation: no I/O, no
clocks; the daemon, the simulator and the bench run the same objects."""
