"""
The simulated suction grasp benchmark (the paper's Tables II and III), ``moransac grasp-bench``.
"""
