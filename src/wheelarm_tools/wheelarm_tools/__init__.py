"""wheelarm_tools: the package on top of the stack.

The ``wheelarm`` command, the studies (robustness, region of attraction, the
Fig. 7 comparison), the figures, the report of a recorded run and the main job
(``demo``). It depends on wheelarm_control, wheelarm_sim and wheelarm_bag;
nothing depends on it.
"""
