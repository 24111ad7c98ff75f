# fem-drum on Debian 13: the same package list as scripts/fenicsx-env.
#   docker build -t fem-drum . && docker run --rm -v "$PWD/out:/opt/fem-drum/out" fem-drum
# The default command runs the main demo (axial bands, Figs. 4-5) on 2 ranks.
FROM debian:trixie

COPY env/debian-packages.txt /tmp/debian-packages.txt
RUN apt-get update \
 && sed -e 's/#.*//' /tmp/debian-packages.txt | xargs apt-get install -y --no-install-recommends \
 && rm -rf /var/lib/apt/lists/*

ENV OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_btl=self,vader \
    OMP_NUM_THREADS=1 \
    MPLBACKEND=Agg

WORKDIR /opt/fem-drum
COPY . .
RUN python3 -m pip install --no-deps --no-build-isolation --break-system-packages . \
 && fem-drum --version

CMD ["mpirun", "-n", "2", "python3", "demos/axial_bands.py", "--out", "out/axial"]
