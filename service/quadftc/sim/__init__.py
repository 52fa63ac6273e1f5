"""Scenarios, fault schedules, metrics and the in-process co-simulation driver."""
