"""Training of HALFlow in JAX on the reference's own network code
(halflow_ref.network.forward_centred with the backend of jax_backend.py)."""
