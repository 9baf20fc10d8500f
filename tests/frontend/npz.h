// A small reader for NumPy .npy arrays and .npz archives (stored or deflated), for test fixtures.
#pragma once

#include <string>
#include <vector>

namespace fathom {

// A little-endian float32 or float64 array, converted to float, in C order.
struct NpyArray {
  std::vector<int> shape;
  std::vector<float> data;
};

// Reads array `name` (e.g. "arr_0") from the .npz archive at `path`. On failure returns false
// and sets `error` to one sentence naming the file and what was wrong.
bool ReadNpz(const std::string& path, const std::string& name, NpyArray* array, std::string* error);

// Parses the bytes of one .npy file; `source` names it in error messages.
bool ParseNpy(const std::string& bytes, const std::string& source, NpyArray* array,
              std::string* error);

}  // namespace fathom
