"""Honest randomised evaluation: draw a true world, perceive it, compile, run, judge, tabulate."""
