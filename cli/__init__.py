"""The `robostriker` command line: argument parsing only, every action lives in the library."""
