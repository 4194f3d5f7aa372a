"""Scene pieces shared by the sponge tasks: the top camera, the ArUco marker, the sponge's render mesh."""
