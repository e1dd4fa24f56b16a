"""Helpers shared by the tests: where the fixture data lie (paths), small known inputs (HD and SD
maps, GROUNDED runs, BEV frames, LGPR scenes) and tiny models. Tests import from here, never from a
conftest.py or an experiments/ script (ARCHITECTURE.md, Tests and experiments)."""
