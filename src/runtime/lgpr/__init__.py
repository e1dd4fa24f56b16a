"""LGPR localization on the car (thesis 5.3-5.6, Fig. 5-2): the map tunnel, the correlation localizer,
the LGPRNet localizer and their window geometry, the tracker both feed and the dual EKF behind it."""
