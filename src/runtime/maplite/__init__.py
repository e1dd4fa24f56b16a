"""MapLite (thesis 3.3, Fig. 3-2): perception, localization, planning and the navigation stack."""
