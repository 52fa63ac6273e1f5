"""quadftc: co-simulation of a quadrotor FMU under the dual-rate fault-tolerant adaptive MPC of
Xu, Suleman & Shi, Automatica 153 (2023) 111015."""

__version__ = "0.1.0"
