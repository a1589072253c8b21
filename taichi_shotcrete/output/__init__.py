"""What a run leaves behind besides its figures: VTU/PVD series (``vtk``), off-screen
pictures and movies (``render``), the live GGUI view (``live``), checkpoints
(``checkpoint``), and the hooks the spray run loop calls (``run``)."""
