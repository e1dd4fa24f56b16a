"""Path tracking and actuation shared by MapLite and LGPR: pure pursuit, speed laws, PID (thesis 3.4.1, 5.5)."""
