# Parameters of the replay node, keyed `/**` so that a namespaced or renamed node still reads
# them; test_config_mirrors.py holds them equal to its defaults.
# `bag` is given on the command line (-p bag:=PATH) or by the launch file's bag argument;
# `topics` (a string array, empty = all) is left out: an empty YAML list has no type.
/**:
  ros__parameters:
    rate: 1.0
    loop: false
    delay: 1.0
    start_offset: 0.0
    clock: false
