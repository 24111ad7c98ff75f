// Drum surface [-R, R] x [0, L], periodic in y, refined towards the walls x = +-R.
// Regenerate the shipped mesh with:  python3 meshes/make_meshes.py
R = 4;
L = 32;
h_wall = 0.25;    // mesh size at x = +-R
h_centre = 0.6;   // mesh size at x = 0

Point(1) = {-R, 0, 0, h_wall};
Point(2) = { R, 0, 0, h_wall};
Point(3) = { R, L, 0, h_wall};
Point(4) = {-R, L, 0, h_wall};
Line(1) = {1, 2};   // y = 0
Line(2) = {2, 3};   // x = R
Line(3) = {4, 3};   // y = L, oriented like line 1
Line(4) = {1, 4};   // x = -R
Curve Loop(1) = {1, 2, -3, -4};
Plane Surface(1) = {1};
Periodic Curve {3} = {1} Translate {0, L, 0};
Physical Surface("drum", 1) = {1};

Field[1] = MathEval;
Field[1].F = Sprintf("%g + (%g - %g) * (1 - (x / %g)^2)", h_wall, h_centre, h_wall, R);
Background Field = 1;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.Algorithm = 6;
