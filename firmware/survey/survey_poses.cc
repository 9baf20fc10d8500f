// Survey pose correction: parse, move, format, line by line.
#include "firmware/survey/survey_poses.h"

#include "firmware/survey/survey_format.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>

namespace fathom {
namespace {

const Rigid3d* Find(const PoseCorrections& corrections, int64_t t_ns) {
  auto it = corrections.find(t_ns);
  return it == corrections.end() ? nullptr : &it->second;
}

Rigid3d Moved(const Rigid3d& d, const Rigid3d& world_from_cam, PoseCorrectionCount* count) {
  const Rigid3d moved = d * world_from_cam;
  count->max_shift_m =
      std::max(count->max_shift_m, (moved.translation() - world_from_cam.translation()).norm());
  return moved;
}

// Calls `line_fn` on every line (without '\n'); a final line without '\n' is passed with
// `complete` false. The returned text is what line_fn appended.
std::string EachLine(std::string_view text,
                     const std::function<void(std::string_view, bool, std::string*)>& line_fn) {
  std::string out;
  out.reserve(text.size() + text.size() / 16);
  size_t begin = 0;
  while (begin < text.size()) {
    const size_t end = text.find('\n', begin);
    const bool complete = end != std::string_view::npos;
    const std::string_view line =
        text.substr(begin, complete ? end - begin : std::string_view::npos);
    line_fn(line, complete, &out);
    begin = complete ? end + 1 : text.size();
  }
  return out;
}

void Keep(std::string_view line, bool complete, std::string* out) {
  out->append(line);
  if (complete) out->push_back('\n');
}

}  // namespace

std::string CorrectTrajectoryCsv(std::string_view text, const PoseCorrections& corrections,
                                 PoseCorrectionCount* count) {
  bool header = true;
  return EachLine(text, [&](std::string_view line, bool complete, std::string* out) {
    TrajectoryRow row;
    std::string error;
    const bool first = header;
    header = false;
    if (first || !complete || !ParseTrajectoryRow(line, &row, &error))
      return Keep(line, complete, out);
    const Rigid3d* d = Find(corrections, row.t_ns);
    if (d == nullptr) return Keep(line, complete, out);
    row.world_from_cam0 = Moved(*d, row.world_from_cam0, count);
    ++count->rows;
    FormatTrajectoryRow(row, out);
  });
}

std::string CorrectImagesCsv(std::string_view text, const PoseCorrections& corrections,
                             PoseCorrectionCount* count) {
  bool header = true;
  return EachLine(text, [&](std::string_view line, bool complete, std::string* out) {
    ImageRow row;
    std::string error;
    const bool first = header;
    header = false;
    if (first || !complete || !ParseImageRow(line, &row, &error)) return Keep(line, complete, out);
    const Rigid3d* d = Find(corrections, row.t_ns);
    if (d == nullptr) return Keep(line, complete, out);
    row.world_from_cam0 = Moved(*d, row.world_from_cam0, count);
    row.world_from_cam1 = *d * row.world_from_cam1;
    ++count->rows;
    FormatImageRow(row, out);
  });
}

std::string CorrectTrajectoryTum(std::string_view text, const PoseCorrections& corrections,
                                 PoseCorrectionCount* count) {
  return EachLine(text, [&](std::string_view line, bool complete, std::string* out) {
    long long seconds = 0, nanos = 0;
    std::array<double, 7> tum{};
    const std::string copy(line);
    int used = 0;
    const int n =
        std::sscanf(copy.c_str(), "%lld.%9lld %lf %lf %lf %lf %lf %lf %lf%n", &seconds, &nanos,
                    &tum[0], &tum[1], &tum[2], &tum[3], &tum[4], &tum[5], &tum[6], &used);
    if (!complete || n != 9 || used != static_cast<int>(copy.size()))
      return Keep(line, complete, out);
    const int64_t t_ns = seconds * 1'000'000'000LL + nanos;
    const Rigid3d* d = Find(corrections, t_ns);
    if (d == nullptr) return Keep(line, complete, out);
    FormatTumRow(t_ns, Moved(*d, Rigid3d::FromTum(tum), count), out);
  });
}

}  // namespace fathom
