// Tests of TimestampPairer: matching, drops of every kind, and a randomised two-camera stream.
#include "drivers/camera/pairing/timestamp_pairer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>
#include <set>
#include <vector>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;

StampedBuffer L(int64_t t_ns, uint32_t id) { return {StereoSide::kLeft, t_ns, id}; }
StampedBuffer R(int64_t t_ns, uint32_t id) { return {StereoSide::kRight, t_ns, id}; }

std::vector<uint32_t> ReleasedIds(const TimestampPairer::Result& result) {
  std::vector<uint32_t> ids;
  for (int i = 0; i < result.num_released; ++i) ids.push_back(result.released[i].id);
  return ids;
}

TEST(TimestampPairerTest, PairsInterleavedFramesWithinTolerance) {
  TimestampPairer pairer(2 * kMs);
  auto r = pairer.Push(L(100 * kMs, 1));
  EXPECT_FALSE(r.pair);
  EXPECT_EQ(r.num_released, 0);
  EXPECT_EQ(pairer.num_pending(), 1);
  r = pairer.Push(R(101 * kMs, 11));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 1u);
  EXPECT_EQ(r.pair->right.id, 11u);
  EXPECT_EQ(r.pair->skew_ns, 1 * kMs);
  EXPECT_EQ(pairer.num_pending(), 0);
  // Right first this time, and right earlier than left: negative skew.
  r = pairer.Push(R(132 * kMs, 12));
  EXPECT_FALSE(r.pair);
  r = pairer.Push(L(133 * kMs, 2));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 2u);
  EXPECT_EQ(r.pair->right.id, 12u);
  EXPECT_EQ(r.pair->skew_ns, -1 * kMs);
  EXPECT_EQ(pairer.counters().pairs, 2u);
}

TEST(TimestampPairerTest, ToleranceIsInclusive) {
  TimestampPairer pairer(2 * kMs);
  pairer.Push(L(100 * kMs, 1));
  auto r = pairer.Push(R(102 * kMs, 2));
  ASSERT_TRUE(r.pair);
  pairer.Push(L(200 * kMs, 3));
  r = pairer.Push(R(202 * kMs + 1, 4));
  EXPECT_FALSE(r.pair);
  // Left 3 can never pair now: right moved past it by more than the tolerance.
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({3}));
  EXPECT_EQ(r.reasons[0], DropReason::kUnmatched);
  EXPECT_EQ(pairer.num_pending(), 1);  // right 4 waits
}

TEST(TimestampPairerTest, NewFrameTooEarlyForPendingIsDroppedAtOnce) {
  TimestampPairer pairer(2 * kMs);
  pairer.Push(R(110 * kMs, 20));
  // Left 100 is 10 ms before the pending right: nothing later from the right can pair it.
  auto r = pairer.Push(L(100 * kMs, 1));
  EXPECT_FALSE(r.pair);
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({1}));
  EXPECT_EQ(pairer.num_pending(), 1);
  EXPECT_EQ(pairer.counters().unmatched[0], 1u);
  EXPECT_EQ(pairer.counters().unmatched[1], 0u);
  r = pairer.Push(L(111 * kMs, 2));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->right.id, 20u);
}

TEST(TimestampPairerTest, LeftFrameAfterRightMovedOnIsDroppedEvenWithNothingPending) {
  TimestampPairer pairer(2 * kMs);
  pairer.Push(L(100 * kMs, 1));
  pairer.Push(R(100 * kMs, 10));  // pair
  pairer.Push(R(133 * kMs, 11));
  pairer.Push(L(166 * kMs, 3));  // drops right 11, left 3 pending
  EXPECT_EQ(pairer.counters().unmatched[1], 1u);
  // A late left frame (delivered late but in order for the left camera) from 140 ms: the
  // right camera already delivered 133 and nothing is pending on the right.
  TimestampPairer pairer2(2 * kMs);
  pairer2.Push(R(133 * kMs, 11));
  pairer2.Push(L(133 * kMs, 2));  // pair, nothing pending
  pairer2.Push(R(166 * kMs, 12));
  pairer2.Push(L(199 * kMs, 4));  // drops right 12 (unmatched); left 4 pending
  auto r = pairer2.Push(R(200 * kMs, 13));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 4u);
  // Now right is at 200 with nothing pending; a left at 150 would be out of order anyway,
  // but a right-side frame far behind the left is dropped on arrival.
  pairer2.Push(L(233 * kMs, 5));
  auto r2 = pairer2.Push(R(210 * kMs, 14));  // 23 ms before pending left 5
  EXPECT_EQ(ReleasedIds(r2), std::vector<uint32_t>({14}));
}

TEST(TimestampPairerTest, PicksClosestOfSeveralCandidates) {
  TimestampPairer pairer(5 * kMs, 4);
  pairer.Push(L(100 * kMs, 1));
  pairer.Push(L(104 * kMs, 2));
  pairer.Push(L(107 * kMs, 3));
  EXPECT_EQ(pairer.num_pending(), 3);
  auto r = pairer.Push(R(105 * kMs, 10));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 2u);  // 1 ms away; 3 is 2 ms away, 1 is 5 ms away
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({1}));
  EXPECT_EQ(pairer.num_pending(), 1);  // left 3 may still pair with a later right
  r = pairer.Push(R(108 * kMs, 11));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 3u);
}

TEST(TimestampPairerTest, OutOfOrderAndRepeatedTimestampsAreDropped) {
  TimestampPairer pairer(2 * kMs);
  pairer.Push(L(100 * kMs, 1));
  auto r = pairer.Push(L(100 * kMs, 2));
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({2}));
  EXPECT_EQ(r.reasons[0], DropReason::kOutOfOrder);
  r = pairer.Push(L(90 * kMs, 3));
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({3}));
  EXPECT_EQ(pairer.counters().out_of_order, 2u);
  EXPECT_EQ(pairer.num_pending(), 1);
  r = pairer.Push(R(100 * kMs, 4));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 1u);
  // After ResetOrdering (camera restarted, clock jumped back) old times are accepted again.
  pairer.ResetOrdering();
  r = pairer.Push(L(10 * kMs, 5));
  EXPECT_EQ(r.num_released, 0);
  r = pairer.Push(R(10 * kMs, 6));
  ASSERT_TRUE(r.pair);
}

TEST(TimestampPairerTest, StalledCameraOverflowsOldestFirst) {
  TimestampPairer pairer(2 * kMs, 3);
  for (uint32_t i = 0; i < 3; ++i) {
    auto r = pairer.Push(L((100 + 33 * i) * kMs, i));
    EXPECT_EQ(r.num_released, 0);
  }
  EXPECT_EQ(pairer.num_pending(), 3);
  auto r = pairer.Push(L(199 * kMs, 3));
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({0}));
  EXPECT_EQ(r.reasons[0], DropReason::kOverflow);
  r = pairer.Push(L(232 * kMs, 4));
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({1}));
  EXPECT_EQ(pairer.num_pending(), 3);
  EXPECT_EQ(pairer.counters().overflow, 2u);
  // The right camera comes back: old lefts go, the matching one pairs.
  r = pairer.Push(R(232 * kMs + 500'000, 50));
  ASSERT_TRUE(r.pair);
  EXPECT_EQ(r.pair->left.id, 4u);
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({2, 3}));
  EXPECT_EQ(pairer.counters().unmatched[0], 2u);
  EXPECT_EQ(pairer.num_pending(), 0);
}

TEST(TimestampPairerTest, ReleaseOlderThanAndFlushGiveBuffersBack) {
  TimestampPairer pairer(2 * kMs, 4);
  pairer.Push(R(100 * kMs, 1));
  pairer.Push(R(133 * kMs, 2));
  pairer.Push(R(166 * kMs, 3));
  auto r = pairer.ReleaseOlderThan(140 * kMs);
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({1, 2}));
  EXPECT_EQ(r.reasons[0], DropReason::kStale);
  EXPECT_EQ(pairer.counters().stale, 2u);
  r = pairer.ReleaseOlderThan(140 * kMs);
  EXPECT_EQ(r.num_released, 0);
  r = pairer.Flush();
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({3}));
  EXPECT_EQ(r.reasons[0], DropReason::kFlushed);
  EXPECT_EQ(pairer.num_pending(), 0);
  EXPECT_EQ(pairer.counters().flushed, 1u);
  r = pairer.Flush();
  EXPECT_EQ(r.num_released, 0);
}

TEST(TimestampPairerTest, MaxPendingIsClamped) {
  TimestampPairer pairer(kMs, 100);
  for (uint32_t i = 0; i < 20; ++i) pairer.Push(L(i * 10 * kMs + 1, i));
  EXPECT_EQ(pairer.num_pending(), TimestampPairer::kMaxPending);
  TimestampPairer one(kMs, 0);
  one.Push(L(1, 0));
  auto r = one.Push(L(2, 1));
  EXPECT_EQ(ReleasedIds(r), std::vector<uint32_t>({0}));
  EXPECT_EQ(one.num_pending(), 1);
}

TEST(TimestampPairerTest, DropReasonNames) {
  EXPECT_STREQ(DropReasonName(DropReason::kUnmatched), "unmatched");
  EXPECT_STREQ(DropReasonName(DropReason::kOutOfOrder), "out-of-order");
  EXPECT_STREQ(DropReasonName(DropReason::kOverflow), "overflow");
  EXPECT_STREQ(DropReasonName(DropReason::kStale), "stale");
  EXPECT_STREQ(DropReasonName(DropReason::kFlushed), "flushed");
}

// Two cameras at 30 Hz with a fixed phase offset, timestamp jitter, frames lost on either
// camera, and delivery order shuffled between the cameras (each camera stays in order). Every
// buffer must come back exactly once; every pair must be the same exposure (same frame index);
// every frame index both cameras delivered must pair.
struct Simulation {
  int64_t period_ns;
  int64_t offset_ns;
  int64_t jitter_ns;
  double loss;
  int max_lag;  // how many frames one camera's delivery may run ahead of the other's
};

void RunSimulation(const Simulation& sim, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int64_t> jitter(-sim.jitter_ns, sim.jitter_ns);
  std::bernoulli_distribution lost(sim.loss);
  constexpr int kFrames = 3000;
  std::vector<StampedBuffer> cams[2];
  std::map<uint32_t, int> frame_of;  // id -> frame index
  std::set<int> delivered[2];
  uint32_t next_id = 0;
  for (int k = 0; k < kFrames; ++k) {
    for (int s = 0; s < 2; ++s) {
      if (lost(rng)) continue;
      const int64_t t =
          1'000'000'000 + k * sim.period_ns + (s == 1 ? sim.offset_ns : 0) + jitter(rng);
      const uint32_t id = next_id++;
      cams[s].push_back({s == 0 ? StereoSide::kLeft : StereoSide::kRight, t, id});
      frame_of[id] = k;
      delivered[s].insert(k);
    }
  }
  // Interleave: pick a camera at random, but neither may run more than max_lag frames ahead.
  // Pending buffers can exceed max_lag when the other camera lost frames in a row, so give the
  // pairer its full capacity; the seeds are fixed, so no run overflows.
  TimestampPairer pairer(sim.period_ns / 2 - 1, TimestampPairer::kMaxPending);
  std::multiset<uint32_t> returned;
  std::set<int> paired_frames;
  auto absorb = [&](const TimestampPairer::Result& r) {
    if (r.pair) {
      returned.insert(r.pair->left.id);
      returned.insert(r.pair->right.id);
      const int kl = frame_of.at(r.pair->left.id);
      const int kr = frame_of.at(r.pair->right.id);
      ASSERT_EQ(kl, kr) << "mis-paired frames " << kl << " and " << kr;
      ASSERT_LE(std::abs(r.pair->skew_ns), pairer.tolerance_ns());
      paired_frames.insert(kl);
    }
    for (int i = 0; i < r.num_released; ++i) returned.insert(r.released[i].id);
  };
  size_t pos[2] = {0, 0};
  std::bernoulli_distribution pick_left(0.5);
  while (pos[0] < cams[0].size() || pos[1] < cams[1].size()) {
    int s;
    if (pos[0] == cams[0].size()) {
      s = 1;
    } else if (pos[1] == cams[1].size()) {
      s = 0;
    } else {
      const int k0 = frame_of.at(cams[0][pos[0]].id);
      const int k1 = frame_of.at(cams[1][pos[1]].id);
      if (k0 - k1 > sim.max_lag) {
        s = 1;
      } else if (k1 - k0 > sim.max_lag) {
        s = 0;
      } else {
        s = pick_left(rng) ? 0 : 1;
      }
    }
    absorb(pairer.Push(cams[s][pos[s]++]));
    if (testing::Test::HasFatalFailure()) return;
  }
  absorb(pairer.Flush());
  ASSERT_EQ(returned.size(), next_id);
  for (uint32_t id = 0; id < next_id; ++id) ASSERT_EQ(returned.count(id), 1u) << id;
  std::vector<int> both;
  std::set_intersection(delivered[0].begin(), delivered[0].end(), delivered[1].begin(),
                        delivered[1].end(), std::back_inserter(both));
  EXPECT_EQ(paired_frames.size(), both.size());
  const PairerCounters& c = pairer.counters();
  EXPECT_EQ(c.pairs, paired_frames.size());
  EXPECT_EQ(c.out_of_order, 0u);
  EXPECT_EQ(c.overflow, 0u);
  EXPECT_EQ(2 * c.pairs + c.unmatched[0] + c.unmatched[1] + c.flushed + c.overflow, next_id);
}

TEST(TimestampPairerTest, RandomisedStreamsSyncedCameras) {
  for (uint32_t seed = 1; seed <= 5; ++seed) {
    RunSimulation({33'333'333, 0, 200'000, 0.05, 2}, seed);
  }
}

TEST(TimestampPairerTest, RandomisedStreamsFreeRunningPhaseOffset) {
  // Unsynchronised cameras: the right runs 12 ms behind, jitter 1 ms, 10% loss, lag up to 3.
  for (uint32_t seed = 10; seed <= 14; ++seed) {
    RunSimulation({33'333'333, 12'000'000, 1'000'000, 0.10, 3}, seed);
  }
}

TEST(TimestampPairerTest, RandomisedStreamsNoLossPairsEverything) {
  Simulation sim{16'666'667, -3'000'000, 100'000, 0.0, 1};
  RunSimulation(sim, 99);
}

}  // namespace
}  // namespace fathom
