"""Code generation and proof: the reference step (the executable specification), the C emitter,
the batched reference, and the bit-for-bit verification on the host and across compilers."""
