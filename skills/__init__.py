"""Stage I/II: the motion tracker and skill distillation (later issues)."""
