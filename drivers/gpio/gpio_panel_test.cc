// Tests of GpioPanelConfig checks and of GpioPanel over FakeGpioLines on a simulated clock.
#include "drivers/gpio/gpio_panel.h"

#include <gtest/gtest.h>

#include <vector>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;

GpioPanelConfig TwoButtonsAndLed() {
  GpioPanelConfig config;
  config.buttons = {{"record", 17, true, "pull-up"}, {"mark", 27, true, "pull-up"}};
  config.led.line = 22;
  return config;
}

struct Rig {
  FakeGpioLines* lines;
  std::unique_ptr<GpioPanel> panel;
};

Rig MakeRig(const GpioPanelConfig& config) {
  auto lines = std::make_unique<FakeGpioLines>(static_cast<int>(config.buttons.size()),
                                               config.led.line >= 0 ? 1 : 0);
  FakeGpioLines* raw = lines.get();
  return {raw, std::make_unique<GpioPanel>(config, std::move(lines))};
}

void RunUntil(Rig& rig, int64_t t_ns) {
  while (rig.lines->NowNs() < t_ns) ASSERT_TRUE(rig.panel->Step());
}

std::vector<ButtonEvent> Drain(GpioPanel& panel) {
  std::vector<ButtonEvent> events;
  ButtonEvent e;
  while (panel.NextEvent(&e)) events.push_back(e);
  return events;
}

TEST(GpioPanelConfigTest, AcceptsTheDefaultPanel) {
  std::string error;
  EXPECT_TRUE(ValidateGpioPanelConfig(TwoButtonsAndLed(), &error)) << error;
  EXPECT_TRUE(ValidateGpioPanelConfig(GpioPanelConfig(), &error)) << error;
}

TEST(GpioPanelConfigTest, BadValuesNameTheField) {
  struct Case {
    void (*edit)(GpioPanelConfig*);
    const char* expected;
  };
  const std::vector<Case> cases = {
      {[](GpioPanelConfig* c) { c->buttons[1].line = 17; },
       "gpio.buttons[1] 'mark': line 17 is already used by button 'record'"},
      {[](GpioPanelConfig* c) { c->buttons[1].name = "record"; },
       "gpio.buttons[1] 'record': the name is already used by the button on line 17"},
      {[](GpioPanelConfig* c) { c->buttons[0].line = -2; },
       "gpio.buttons[0] 'record': expected a line offset >= 0, got -2"},
      {[](GpioPanelConfig* c) { c->buttons[0].name = ""; },
       "gpio.buttons[0]: expected a non-empty name"},
      {[](GpioPanelConfig* c) { c->buttons[0].bias = "up"; },
       "gpio.buttons[0] 'record': bias: expected pull-up, pull-down, disable or as-is, got 'up'"},
      {[](GpioPanelConfig* c) { c->led.line = 27; },
       "gpio.led: line 27 is already used by button 'mark'"},
      {[](GpioPanelConfig* c) { c->debounce_ms = -1; },
       "gpio.debounce_ms: expected 0..1000 ms, got -1"},
      {[](GpioPanelConfig* c) { c->long_press_ms = 10; },
       "gpio.long_press_ms: expected more than debounce_ms"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    GpioPanelConfig config = TwoButtonsAndLed();
    cases[i].edit(&config);
    std::string error;
    EXPECT_FALSE(ValidateGpioPanelConfig(config, &error)) << "case " << i;
    EXPECT_NE(error.find(cases[i].expected), std::string::npos)
        << "case " << i << " got: " << error;
  }
  // Open refuses a bad config before touching any chip.
  GpioPanelConfig config = TwoButtonsAndLed();
  config.led.line = 17;
  std::string error;
  EXPECT_EQ(GpioPanel::Open(config, &error), nullptr);
  EXPECT_NE(error.find("gpio.led: line 17"), std::string::npos) << error;
}

TEST(GpioPanelTest, BouncyClickBecomesOneClickAndAcknowledgeFlash) {
  Rig rig = MakeRig(TwoButtonsAndLed());
  rig.panel->SetLedPattern(LedPattern::kSolid);
  rig.lines->SchedulePress(1, 1000 * kMs, 300 * kMs, /*bounces=*/5, /*bounce_ns=*/2 * kMs);
  RunUntil(rig, 3000 * kMs);
  const std::vector<ButtonEvent> events = Drain(*rig.panel);
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[0].type, ButtonEventType::kDown);
  EXPECT_EQ(events[0].button, 1);
  EXPECT_EQ(events[0].t_ns, (1000 + 12 + 30) * kMs);  // last bounce at +12 ms
  EXPECT_EQ(events[1].type, ButtonEventType::kUp);
  EXPECT_EQ(events[2].type, ButtonEventType::kClick);
  EXPECT_EQ(events[2].t_ns, (1300 + 12 + 30) * kMs);
  EXPECT_EQ(rig.panel->button_name(events[2].button), "mark");
  EXPECT_EQ(rig.panel->FindButton("record"), 0);
  EXPECT_EQ(rig.panel->FindButton("nope"), -1);
  const GpioPanelCounters counters = rig.panel->Counters();
  EXPECT_EQ(counters.edges, 14u);  // 2 edges + 2 × (5 bounces + 1 settle)
  EXPECT_EQ(counters.events, 3u);
  // The LED went on (solid), then the 2-cycle fast-blink acknowledgement at the click, then
  // back to solid: off/on flips right after the click time.
  const auto log = rig.lines->output_log();
  ASSERT_GE(log.size(), 4u);
  EXPECT_TRUE(log[0].active);
  int flips_after_click = 0;
  for (const auto& change : log) {
    if (change.t_ns >= events[2].t_ns && change.t_ns <= events[2].t_ns + 400 * kMs) {
      ++flips_after_click;
    }
  }
  EXPECT_EQ(flips_after_click, 4);  // off, on, off, on (then solid stays on)
  EXPECT_TRUE(rig.lines->output(0));
}

TEST(GpioPanelTest, LongPressWhileHeldAndLedPatternTiming) {
  GpioPanelConfig config = TwoButtonsAndLed();
  config.acknowledge = false;
  Rig rig = MakeRig(config);
  rig.panel->SetLedPattern(LedPattern::kDoubleFlash);
  rig.lines->SchedulePress(0, 500 * kMs, 4000 * kMs);
  RunUntil(rig, 2100 * kMs);
  std::vector<ButtonEvent> events = Drain(*rig.panel);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].type, ButtonEventType::kDown);
  EXPECT_EQ(events[1].type, ButtonEventType::kLongPress);
  EXPECT_EQ(events[1].t_ns, (500 + 30 + 1500) * kMs);
  RunUntil(rig, 6000 * kMs);
  events = Drain(*rig.panel);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].type, ButtonEventType::kUp);
  // The panel wakes at the LED's edges, so the fake clock puts each change exactly on time:
  // double flash = on at 0, off 100, on 300, off 400, next cycle at 1500.
  const auto log = rig.lines->output_log();
  ASSERT_GE(log.size(), 8u);
  const int64_t expect[] = {0, 100, 300, 400, 1500, 1600, 1800, 1900};
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(log[i].t_ns, expect[i] * kMs) << i;
    EXPECT_EQ(log[i].active, i % 2 == 0) << i;
  }
}

TEST(GpioPanelTest, QueueIsBoundedAndCountsDrops) {
  GpioPanelConfig config = TwoButtonsAndLed();
  config.led.line = -1;
  Rig rig = MakeRig(config);
  for (int i = 0; i < 20; ++i) rig.lines->SchedulePress(0, (1000 + i * 200) * kMs, 100 * kMs);
  RunUntil(rig, 6000 * kMs);
  const GpioPanelCounters counters = rig.panel->Counters();
  EXPECT_EQ(counters.events, 60u);  // down, up, click × 20
  EXPECT_EQ(counters.events_dropped, 60u - GpioPanel::kQueueCapacity);
  const std::vector<ButtonEvent> events = Drain(*rig.panel);
  ASSERT_EQ(events.size(), static_cast<size_t>(GpioPanel::kQueueCapacity));
  EXPECT_EQ(events.back().type, ButtonEventType::kClick);  // newest kept, oldest dropped
  EXPECT_EQ(events.back().t_ns, (1000 + 19 * 200 + 100 + 30) * kMs);
}

TEST(GpioPanelTest, FailedLinesStopThePanel) {
  Rig rig = MakeRig(TwoButtonsAndLed());
  EXPECT_TRUE(rig.panel->Step());
  rig.lines->Fail();
  EXPECT_FALSE(rig.panel->Step());
  EXPECT_TRUE(rig.panel->Counters().failed);
}

TEST(GpioPanelTest, ThreadDeliversEventsToWaitEvent) {
  Rig rig = MakeRig(TwoButtonsAndLed());
  rig.lines->SchedulePress(0, 100 * kMs, 200 * kMs);
  rig.panel->Start();
  ButtonEvent event;
  std::vector<ButtonEventType> types;
  while (types.size() < 3 && rig.panel->WaitEvent(10'000, &event)) types.push_back(event.type);
  rig.panel->Stop();
  EXPECT_EQ(types, std::vector<ButtonEventType>(
                       {ButtonEventType::kDown, ButtonEventType::kUp, ButtonEventType::kClick}));
  rig.panel->Stop();  // idempotent
}

TEST(GpioPanelTest, OpeningAMissingChipGivesOneClearError) {
  GpioPanelConfig config = TwoButtonsAndLed();
  config.chip = "/dev/no-such-gpiochip";
  std::string error;
  EXPECT_EQ(GpioPanel::Open(config, &error), nullptr);
  EXPECT_NE(error.find("/dev/no-such-gpiochip"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
