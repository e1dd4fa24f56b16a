"""MapLite localization (thesis 3.3.3): topometric registration of the SD map and its road distance map."""
