"""Stage III: the residual latent boxing policy and latent-space NFSP (later issues)."""
