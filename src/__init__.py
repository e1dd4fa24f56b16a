"""maplite: driving without HD prior maps (Ort, MIT 2022). Importable package root."""
