"""The fault suite: bad inputs and faults fed to every reader, writer and runtime loop (ARCHITECTURE.md "Errors and safety")."""
