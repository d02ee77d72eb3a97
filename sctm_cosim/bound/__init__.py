"""The relaxed optimal-control bound (issue #18): the relaxed problem, its rounding to schedules, the command."""
