// Winograd F(m x m, 3 x 3) transform matrices (Lavin & Gray 2016), m = 2 and 4, alpha = m + 2:
//   Y (m x m) = A^T [ (G g G^T) (.) (B^T d B) ] A
// for one channel pair, g the 3 x 3 kernel, d an alpha x alpha input tile, (.) the elementwise
// product; over channels the elementwise products become alpha^2 GEMMs (Cin x Cout each).
// Interpolation points: F(2): 0, 1, -1, inf; F(4): 0, 1, -1, 2, -2, inf.
//
// Plain constexpr data only (no functions): the scalar reference twin, the drivers, the error
// bound and the tests read these; the SIMD kernels (winograd_impl.hpp) hard-code the same
// matrices as add / FMA sequences and are tested against these.
#pragma once

namespace hands::kernels::wino {

struct F2 {
  static constexpr int m = 2, a = 4;
  static constexpr double BT[4][4] = {{1, 0, -1, 0}, {0, 1, 1, 0}, {0, -1, 1, 0}, {0, 1, 0, -1}};
  static constexpr double G[4][3] = {{1, 0, 0}, {0.5, 0.5, 0.5}, {0.5, -0.5, 0.5}, {0, 0, 1}};
  static constexpr double AT[2][4] = {{1, 1, 1, 0}, {0, 1, -1, -1}};
};

struct F4 {
  static constexpr int m = 4, a = 6;
  static constexpr double BT[6][6] = {{4, 0, -5, 0, 1, 0},   {0, -4, -4, 1, 1, 0},
                                      {0, 4, -4, -1, 1, 0},  {0, -2, -1, 2, 1, 0},
                                      {0, 2, -1, -2, 1, 0},  {0, 4, 0, -5, 0, 1}};
  static constexpr double G[6][3] = {{1.0 / 4, 0, 0},
                                     {-1.0 / 6, -1.0 / 6, -1.0 / 6},
                                     {-1.0 / 6, 1.0 / 6, -1.0 / 6},
                                     {1.0 / 24, 1.0 / 12, 1.0 / 6},
                                     {1.0 / 24, -1.0 / 12, 1.0 / 6},
                                     {0, 0, 1}};
  static constexpr double AT[4][6] = {{1, 1, 1, 1, 1, 0},
                                      {0, 1, -1, 2, -2, 0},
                                      {0, 1, 1, 4, 4, 0},
                                      {0, 1, -1, 8, -8, 1}};
};

}  // namespace hands::kernels::wino
