//! Non-rigid registration on the sphere by Horn-Schunck optical flow (cube map and equirectangular grids).
