"""Signals of the simulated world that the robot's hardware reacts to: the wrench on the tool
(what the strain gauges feel) and external forces pushed onto the tool. They come from the
plant (ground truth) and reach the controllers only through ``mm_drake.hardware``."""
