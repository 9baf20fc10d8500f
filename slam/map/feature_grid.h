// FeatureGrid: keypoints binned in image cells for radius queries in projection search.
#pragma once

#include <Eigen/Core>

#include <vector>

namespace fathom {

// Cells of `cell_px` pixels over a width × height image, stored as a CSR index, so building it
// for each frame reuses its buffers and queries are proportional to the window, not the image.
class FeatureGrid {
 public:
  // Bins points (x[i], y[i]); `x` and `y` are read through the accessor `xy(i)`.
  template <typename XyFn>
  void Build(int count, int width, int height, XyFn xy, int cell_px = 24) {
    cell_px_ = cell_px;
    cols_ = (width + cell_px - 1) / cell_px;
    rows_ = (height + cell_px - 1) / cell_px;
    start_.assign(static_cast<size_t>(cols_) * rows_ + 1, 0);
    cell_of_.resize(count);
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector2f p = xy(i);
      const int c = Clamp(p.x() / cell_px_, cols_);
      const int r = Clamp(p.y() / cell_px_, rows_);
      cell_of_[i] = r * cols_ + c;
      ++start_[cell_of_[i] + 1];
    }
    for (size_t k = 1; k < start_.size(); ++k) start_[k] += start_[k - 1];
    items_.resize(count);
    fill_.assign(start_.begin(), start_.end() - 1);
    for (int i = 0; i < count; ++i) items_[fill_[cell_of_[i]]++] = i;
  }

  // Appends to `out` the indices of points in the cells overlapping the square of half-size
  // `radius` around (x, y); the caller checks the exact distance.
  void Query(float x, float y, float radius, std::vector<int>* out) const {
    if (cols_ == 0) return;
    const int c0 = Clamp((x - radius) / cell_px_, cols_);
    const int c1 = Clamp((x + radius) / cell_px_, cols_);
    const int r0 = Clamp((y - radius) / cell_px_, rows_);
    const int r1 = Clamp((y + radius) / cell_px_, rows_);
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const int cell = r * cols_ + c;
        for (int k = start_[cell]; k < start_[cell + 1]; ++k) out->push_back(items_[k]);
      }
    }
  }

 private:
  // The cell index of `v` (in cells) clamped to [0, n), in float before the cast: a pixel read
  // from a file may be anything (1e30, NaN), and an out-of-range float-to-int cast is undefined.
  static int Clamp(float v, int n) {
    if (!(v >= 0.0f)) return 0;  // negative or NaN
    return v >= static_cast<float>(n - 1) ? n - 1 : static_cast<int>(v);
  }

  int cell_px_ = 24;
  int cols_ = 0;
  int rows_ = 0;
  std::vector<int> start_;
  std::vector<int> fill_;
  std::vector<int> items_;
  std::vector<int> cell_of_;
};

}  // namespace fathom
