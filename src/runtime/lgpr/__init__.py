"""LGPR localization on the car (thesis 5.4-5.6, Fig. 5-2): the map tunnel, the correlation localizer,
the LGPRNet localizer and their window geometry."""
