"""Platforms of several struts: the cubic hexapod, its multi-channel design, simulation and C."""
