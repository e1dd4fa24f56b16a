"""Small helpers shared by the entry points (Hydra instantiation, logging)."""
