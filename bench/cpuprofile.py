"""
Run a module as __main__ under cProfile with a CPU-time timer.

``python bench/cpuprofile.py OUT.prof -m MODULE [ARGS...]``: run a module as __main__
under cProfile with a CPU-time timer (time.process_time), so that time a process spends
blocked (waiting for the next message) is not counted; the profile is written when the
module returns (a ROS node: on SIGINT).
"""
import cProfile
import runpy
import sys
import time


def main():
    out, flag, module = sys.argv[1:4]
    if flag != '-m':
        sys.exit(__doc__.strip())
    sys.argv = [module] + sys.argv[4:]
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    try:
        runpy.run_module(module, run_name='__main__', alter_sys=True)
    except SystemExit:
        pass
    finally:
        prof.disable()
        prof.dump_stats(out)


if __name__ == '__main__':
    main()
