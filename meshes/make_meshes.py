"""Generate the shipped meshes from their gmsh sources (needs the gmsh Python API):

scripts/fenicsx-env python3 meshes/make_meshes.py
"""

from pathlib import Path

import gmsh

HERE = Path(__file__).resolve().parent
SOURCES = {"periodic_rectangle.geo": "periodic_rectangle.msh"}


def main():
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        for geo, msh in SOURCES.items():
            gmsh.clear()
            gmsh.open(str(HERE / geo))
            gmsh.model.mesh.generate(2)
            gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
            gmsh.write(str(HERE / msh))
            print(f"wrote {HERE / msh}")
    finally:
        gmsh.finalize()


if __name__ == "__main__":
    main()
