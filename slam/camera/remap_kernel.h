// The grey remap's interior loop per instruction set (remap_kernel.inc; internal to
// slam/camera): the baseline in rectification.cc, AVX2 in rectification_avx2.cc.
#pragma once

#include <cstdint>

namespace fathom::remap {

namespace baseline {
int RemapInteriorRun(const uint8_t* pairs, int pair_stride, const int16_t* m, const uint16_t* f,
                     int u, int end, uint8_t* d);
}  // namespace baseline

namespace avx2 {
// True when this build has the AVX2 loop and the CPU runs it.
bool Available();
int RemapInteriorRun(const uint8_t* pairs, int pair_stride, const int16_t* m, const uint16_t* f,
                     int u, int end, uint8_t* d);
}  // namespace avx2

}  // namespace fathom::remap
