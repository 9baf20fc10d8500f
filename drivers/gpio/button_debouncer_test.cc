// Tests of ButtonDebouncer: bounce, glitches, clicks, long presses, late updates, properties.
#include "drivers/gpio/button_debouncer.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;
using T = ButtonEventType;

struct Recorder {
  ButtonDebouncer debouncer;
  std::vector<ButtonEvent> events;
  void Update(int64_t t_ms, bool pressed) { Add(debouncer.Update(t_ms * kMs, pressed)); }
  void Advance(int64_t t_ms) { Add(debouncer.Advance(t_ms * kMs)); }
  void Add(const ButtonDebouncer::Events& e) {
    for (const ButtonEvent& event : e) events.push_back(event);
  }
  std::vector<T> types() const {
    std::vector<T> out;
    for (const ButtonEvent& e : events) out.push_back(e.type);
    return out;
  }
};

Recorder Make(int64_t debounce_ms = 30, int64_t long_ms = 1500, bool pressed = false) {
  return Recorder{ButtonDebouncer({debounce_ms * kMs, long_ms * kMs}, 3, pressed), {}};
}

TEST(ButtonDebouncerTest, CleanShortPressGivesDownUpClick) {
  Recorder r = Make();
  r.Update(1000, true);
  r.Advance(1029);
  EXPECT_TRUE(r.events.empty());
  EXPECT_FALSE(r.debouncer.pressed());
  r.Advance(1030);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown}));
  EXPECT_EQ(r.events[0].t_ns, 1030 * kMs);
  EXPECT_EQ(r.events[0].button, 3);
  EXPECT_TRUE(r.debouncer.pressed());
  r.Update(1200, false);
  r.Advance(1300);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown, T::kUp, T::kClick}));
  EXPECT_EQ(r.events[1].t_ns, 1230 * kMs);
  EXPECT_EQ(r.events[2].t_ns, 1230 * kMs);
  EXPECT_FALSE(r.debouncer.pressed());
}

TEST(ButtonDebouncerTest, BounceOnPressAndReleaseGivesOneEventEach) {
  Recorder r = Make();
  // Press: the contact chatters for 6 ms.
  r.Update(100, true);
  r.Update(102, false);
  r.Update(103, true);
  r.Update(105, false);
  r.Update(106, true);
  r.Advance(135);
  EXPECT_TRUE(r.events.empty());  // 106 + 30 = 136
  r.Advance(136);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown}));
  EXPECT_EQ(r.events[0].t_ns, 136 * kMs);
  // Release with chatter.
  r.Update(400, false);
  r.Update(401, true);
  r.Update(404, false);
  r.Advance(433);
  EXPECT_EQ(r.events.size(), 1u);
  r.Advance(434);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown, T::kUp, T::kClick}));
  EXPECT_EQ(r.events[1].t_ns, 434 * kMs);
}

TEST(ButtonDebouncerTest, GlitchShorterThanDebounceIsIgnored) {
  Recorder r = Make();
  r.Update(100, true);
  r.Update(129, false);  // 29 ms: not enough
  r.Advance(1000);
  EXPECT_TRUE(r.events.empty());
  EXPECT_FALSE(r.debouncer.pressed());
  // And a release glitch while held does not end the press.
  r.Update(2000, true);
  r.Advance(2030);
  r.Update(2100, false);
  r.Update(2110, true);
  r.Advance(2300);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown}));
  EXPECT_TRUE(r.debouncer.pressed());
}

TEST(ButtonDebouncerTest, ExactlyDebounceCounts) {
  Recorder r = Make();
  r.Update(100, true);
  r.Update(130, false);  // the press held exactly 30 ms: it settles first, then the release
  r.Advance(160);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kUp, T::kClick}));
}

TEST(ButtonDebouncerTest, LongPressFiresWhileHeldAndSuppressesClick) {
  Recorder r = Make();
  r.Update(0, true);
  r.Advance(30);
  r.Advance(1529);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown}));
  r.Advance(1530);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress}));
  EXPECT_EQ(r.events[1].t_ns, 1530 * kMs);
  r.Advance(5000);
  EXPECT_EQ(r.events.size(), 2u);  // fires once
  r.Update(6000, false);
  r.Advance(6100);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress, T::kUp}));
}

TEST(ButtonDebouncerTest, ReleaseJustBeforeLongPressIsAClick) {
  Recorder r = Make();
  r.Update(0, true);
  r.Advance(100);
  r.Update(1499, false);  // held (raw) 1499 ms
  r.Advance(3000);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kUp, T::kClick}));
  EXPECT_EQ(r.events[1].t_ns, 1529 * kMs);
}

TEST(ButtonDebouncerTest, ReleaseAtLongPressTimeIsALongPress) {
  Recorder r = Make();
  r.Update(0, true);
  r.Advance(100);
  r.Update(1500, false);  // held (raw) exactly the long-press time
  r.Advance(3000);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress, T::kUp}));
  EXPECT_EQ(r.events[1].t_ns, 1530 * kMs);
  EXPECT_EQ(r.events[2].t_ns, 1530 * kMs);
}

TEST(ButtonDebouncerTest, ReleaseBounceStraddlingLongPressStillCountsAsHeld) {
  Recorder r = Make();
  r.Update(0, true);
  r.Advance(100);
  // The magnet wobbles at the edge of the reed switch's range around the long-press time.
  r.Update(1520, false);
  r.Advance(1535);  // long press due at 1530 while the release has not settled
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress}));
  r.Update(1540, true);  // back in range: still held
  r.Advance(2000);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress}));
  EXPECT_TRUE(r.debouncer.pressed());
}

TEST(ButtonDebouncerTest, LateUpdateReportsEventsAtTheirTimesInOrder) {
  Recorder r = Make();
  r.Update(0, true);
  r.Advance(10'000);  // nobody looked for 10 s
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress}));
  EXPECT_EQ(r.events[0].t_ns, 30 * kMs);
  EXPECT_EQ(r.events[1].t_ns, 1530 * kMs);
  r.Update(10'000, false);
  r.Update(20'000, true);  // the release settled long ago; the new press starts its window
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown, T::kLongPress, T::kUp}));
  EXPECT_EQ(r.events[2].t_ns, 10'030 * kMs);
  r.Advance(20'030);
  EXPECT_EQ(r.events.back().type, T::kDown);
  EXPECT_EQ(r.events.back().t_ns, 20'030 * kMs);
}

TEST(ButtonDebouncerTest, HeldAtStartUpNeverFiresLongPressOrClick) {
  Recorder r = Make(30, 1500, /*pressed=*/true);
  EXPECT_TRUE(r.debouncer.pressed());
  r.Advance(10'000);
  EXPECT_TRUE(r.events.empty());
  r.Update(10'000, false);
  r.Advance(10'100);
  EXPECT_EQ(r.types(), std::vector<T>({T::kUp}));
  // The next press behaves normally.
  r.Update(11'000, true);
  r.Advance(13'000);
  EXPECT_EQ(r.types(), std::vector<T>({T::kUp, T::kDown, T::kLongPress}));
}

TEST(ButtonDebouncerTest, TimeGoingBackwardsIsClamped) {
  Recorder r = Make();
  r.Update(1000, true);
  r.Update(500, true);  // ignored time; level unchanged
  r.Advance(1030);
  ASSERT_EQ(r.types(), std::vector<T>({T::kDown}));
  EXPECT_EQ(r.events[0].t_ns, 1030 * kMs);
  r.Update(900, false);  // counts as 1030
  r.Advance(1059);
  EXPECT_EQ(r.events.size(), 1u);
  r.Advance(1060);
  EXPECT_EQ(r.events.back().type, T::kClick);
}

TEST(ButtonDebouncerTest, NextDeadline) {
  Recorder r = Make();
  EXPECT_EQ(r.debouncer.NextDeadline(), INT64_MAX);
  r.Update(100, true);
  EXPECT_EQ(r.debouncer.NextDeadline(), 130 * kMs);
  r.Advance(130);
  EXPECT_EQ(r.debouncer.NextDeadline(), 1630 * kMs);
  r.Update(200, false);
  EXPECT_EQ(r.debouncer.NextDeadline(), 230 * kMs);
  r.Advance(230);
  EXPECT_EQ(r.debouncer.NextDeadline(), INT64_MAX);
}

TEST(ButtonDebouncerTest, ZeroDebounceFollowsTheLevel) {
  Recorder r = Make(0, 1000);
  r.Update(5, true);
  r.Advance(5);
  r.Update(7, false);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown}));
  r.Advance(7);
  EXPECT_EQ(r.types(), std::vector<T>({T::kDown, T::kUp, T::kClick}));
}

TEST(ButtonDebouncerTest, EventNames) {
  EXPECT_STREQ(ButtonEventName(T::kDown), "down");
  EXPECT_STREQ(ButtonEventName(T::kUp), "up");
  EXPECT_STREQ(ButtonEventName(T::kClick), "click");
  EXPECT_STREQ(ButtonEventName(T::kLongPress), "long-press");
}

// Random chatter and presses, checked against the definition rather than a second
// implementation: downs and ups alternate; each accepted change happened at an edge to that
// level followed by debounce_ns without edges; every such quiet stretch that differs from the
// accepted state produces a change; click iff up - down < long, long press at down + long.
TEST(ButtonDebouncerTest, RandomisedPropertiesHold) {
  constexpr int64_t kDeb = 30, kLong = 400;
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> gap(1, 120);  // ms between raw edges
    std::bernoulli_distribution advance_between(0.3);
    Recorder r = Make(kDeb, kLong);
    struct Edge {
      int64_t t;
      bool level;
    };
    std::vector<Edge> edges;
    bool level = false;
    int64_t t = 0;
    for (int i = 0; i < 400; ++i) {
      t += gap(rng) * (i % 37 == 0 ? 20 : 1);  // now and then a long hold
      level = !level;
      edges.push_back({t, level});
    }
    for (size_t i = 0; i < edges.size(); ++i) {
      r.Update(edges[i].t, edges[i].level);
      // Sometimes look in between edges too, as the panel thread does at its deadlines.
      if (i + 1 < edges.size() && advance_between(rng)) {
        r.Advance(edges[i].t + (edges[i + 1].t - edges[i].t) / 2);
      }
    }
    const int64_t end = t + 10 * kLong;
    r.Advance(end);

    // Expected accepted changes from the definition.
    std::vector<Edge> accepted;
    bool state = false;
    for (size_t i = 0; i < edges.size(); ++i) {
      const int64_t next = i + 1 < edges.size() ? edges[i + 1].t : INT64_MAX;
      if (edges[i].level != state && next - edges[i].t >= kDeb) {
        accepted.push_back({edges[i].t + kDeb, edges[i].level});
        state = edges[i].level;
      }
    }
    std::vector<ButtonEvent> changes;
    for (const ButtonEvent& e : r.events) {
      if (e.type == T::kDown || e.type == T::kUp) changes.push_back(e);
    }
    ASSERT_EQ(changes.size(), accepted.size()) << "seed " << seed;
    for (size_t i = 0; i < changes.size(); ++i) {
      EXPECT_EQ(changes[i].t_ns, accepted[i].t * kMs) << "seed " << seed << " change " << i;
      EXPECT_EQ(changes[i].type == T::kDown, accepted[i].level) << "seed " << seed;
    }
    // Clicks and long presses per press.
    size_t k = 0;
    int64_t down_t = -1;
    bool saw_long = false;
    for (size_t i = 0; i < r.events.size(); ++i) {
      const ButtonEvent& e = r.events[i];
      if (i > 0) {
        ASSERT_GE(e.t_ns, r.events[i - 1].t_ns) << "events out of time order";
      }
      if (e.type == T::kDown) {
        down_t = e.t_ns;
        saw_long = false;
        ++k;
      } else if (e.type == T::kLongPress) {
        ASSERT_GE(down_t, 0);
        EXPECT_EQ(e.t_ns, down_t + kLong * kMs);
        EXPECT_FALSE(saw_long);
        saw_long = true;
      } else if (e.type == T::kUp) {
        const bool was_long = e.t_ns - down_t >= kLong * kMs;
        EXPECT_EQ(saw_long, was_long) << "seed " << seed;
        const bool click_follows = i + 1 < r.events.size() && r.events[i + 1].type == T::kClick;
        EXPECT_EQ(click_follows, !was_long) << "seed " << seed;
      }
    }
    EXPECT_GT(k, 10u);  // the test exercised presses
  }
}

}  // namespace
}  // namespace fathom
