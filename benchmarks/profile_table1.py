"""Profile the Table 1 analysis: where the time goes, by function.

Runs ``from_frame`` and ``error_table(ts, cv="subject")`` once to warm up,
then once under :mod:`cProfile` (or :mod:`pyinstrument` with
``--pyinstrument``, which shows the call tree), and prints the functions by
own time and by cumulative time.  From the repository root::

    python benchmarks/profile_table1.py --trials 100000
    python benchmarks/profile_table1.py --trials 1088 --repeat 20 --pyinstrument

``ORIENTREG_ROOT=/path/to/checkout`` profiles another checkout (to compare
branches).
"""

import argparse
import cProfile
import os
import pstats
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE)))
sys.path.insert(0, HERE)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, default=100000)
    p.add_argument("--repeat", type=int, default=1, help="profiled runs (default 1)")
    p.add_argument("--cv", default="subject")
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--pyinstrument", action="store_true", help="call tree with pyinstrument")
    a = p.parse_args(argv)
    from orientreg.diagnostics import error_table
    from orientreg.trajectory import TrajectorySet
    from study import make_study

    frame, trials = make_study(a.trials)

    def run():
        ts = TrajectorySet.from_frame(frame, trials=trials)
        return error_table(ts, cv=a.cv)

    run()
    c0, t0 = time.process_time(), time.perf_counter()
    run()
    print(f"{a.trials} trials, {len(frame)} frames: one run {time.perf_counter() - t0:.3f} s "
          f"(cpu {time.process_time() - c0:.3f} s), load average {os.getloadavg()[0]:.2f}")
    if a.pyinstrument:
        from pyinstrument import Profiler

        prof = Profiler(interval=0.0005)
        prof.start()
        for _ in range(a.repeat):
            run()
        prof.stop()
        print(prof.output_text(unicode=False, color=False))
        return
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(a.repeat):
        run()
    prof.disable()
    st = pstats.Stats(prof)
    st.sort_stats("tottime").print_stats(a.top)
    st.sort_stats("cumulative").print_stats(a.top)


if __name__ == "__main__":
    main()
