//! Pictures (PNG) of clouds, flow and trajectories. No GPU.
