// EvidenceRecorder on crafted streams: each symptom, its text, how Explain
// chooses, and the bounds.
#include "engine/evidence/evidence.h"

#include <map>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::evidence {
namespace {

using ::testing::HasSubstr;

const std::vector<std::string> kClasses = {"SAFE", "LOC", "DIS", "UNB"};

v1::FeatureSchema ManipulationSchema() {
  v1::FeatureSchema schema;
  schema.set_encoder("manipulation/v1");
  return schema;
}

// A scene that the test changes between steps; Step() feeds the recorder
// one observation at t = step / 10.
class Scene {
 public:
  explicit Scene(EvidenceOptions options = {})
      : recorder_(ManipulationSchema(), kClasses, options) {}

  v1::ObjectBelief& Object(const std::string& id) {
    v1::ObjectBelief& o = objects_[id];
    if (o.id().empty()) {
      o.set_id(id);
      o.set_existence(v1::EXISTENCE_YES);
    }
    return o;
  }
  void Place(const std::string& id, double x, double y, double z) {
    v1::ObjectBelief& o = Object(id);
    o.mutable_position()->set_x(x);
    o.mutable_position()->set_y(y);
    o.mutable_position()->set_z(z);
  }
  v1::ManipulationObservation& m() { return m_; }
  void Act(v1::ActionType type, uint32_t phase, const std::string& target = "",
           const std::string& support = "") {
    v1::ActionState* a = m_.mutable_action();
    a->set_type(type);
    a->set_phase(phase);
    a->set_target(target);
    a->set_support(support);
  }
  void Step(int n = 1) {
    for (int i = 0; i < n; ++i) {
      v1::Observation o;
      o.set_t(step_ / 10.0);
      *o.mutable_manipulation() = m_;
      for (const auto& [id, belief] : objects_) {
        *o.mutable_manipulation()->add_objects() = belief;
      }
      recorder_.Observe(step_, o, nullptr, m_.action());
      ++step_;
      m_.set_sound(v1::SOUND_CLASS_NO_SOUND);
    }
  }
  uint32_t step() const { return step_; }
  EvidenceRecorder& recorder() { return recorder_; }
  std::vector<v1::Evidence> Explain(const std::string& cause, int onset) {
    return recorder_.Explain(cause, onset);
  }

 private:
  EvidenceRecorder recorder_;
  std::map<std::string, v1::ObjectBelief> objects_;
  v1::ManipulationObservation m_;
  uint32_t step_ = 0;
};

std::vector<v1::Evidence> OfKind(const std::vector<v1::Evidence>& items,
                                 v1::Evidence::Kind kind) {
  std::vector<v1::Evidence> out;
  for (const auto& e : items) {
    if (e.kind() == kind) out.push_back(e);
  }
  return out;
}

TEST(EvidenceTest, AnObjectVanishingUntouched) {
  Scene scene;
  scene.Place("milk_bottle", 0.6, -0.2, 0.1);
  scene.Place("block_a", 0.5, 0.1, 0.025);
  scene.Act(v1::ACTION_TYPE_PICK_UP, 2, "block_a");
  scene.Step(10);
  // A two-step miss is vision's noise, not a change.
  scene.Object("milk_bottle").set_existence(v1::EXISTENCE_NO);
  scene.Step(2);
  scene.Object("milk_bottle").set_existence(v1::EXISTENCE_YES);
  scene.Step(10);
  EXPECT_TRUE(
      OfKind(scene.Explain("DIS", -1), v1::Evidence::KIND_EXISTENCE).empty());
  scene.Object("milk_bottle").set_existence(v1::EXISTENCE_NO);
  scene.Step(5);
  const auto items =
      OfKind(scene.Explain("DIS", 22), v1::Evidence::KIND_EXISTENCE);
  ASSERT_EQ(items.size(), 1u);
  EXPECT_EQ(items[0].text(),
            "milk_bottle: existence yes\u2192no at 2.2 s while no action "
            "touched it");
  EXPECT_EQ(items[0].step(), 22u);
  EXPECT_EQ(items[0].object(), "milk_bottle");
}

TEST(EvidenceTest, TheTargetVanishingWhileTheArmHeadsForIt) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.1, 0.025);
  scene.Act(v1::ACTION_TYPE_PICK_UP, 2, "block_a");
  scene.Step(5);
  scene.Object("block_a").set_existence(v1::EXISTENCE_NO);
  scene.Step(4);
  const auto items = scene.Explain("DIS", 5);
  ASSERT_EQ(items.size(), 1u);
  EXPECT_EQ(items[0].text(),
            "block_a: existence yes\u2192no at 0.5 s while pick_up was "
            "heading for it");
}

TEST(EvidenceTest, DropSoundAndDisplacement) {
  Scene scene;
  scene.Place("block_c", 0.5, 0.0, 0.025);
  scene.Step(5);
  // The hand lifts it (seen moving), then it rests 8.2 cm away.
  scene.Place("block_c", 0.53, 0.0, 0.08);
  scene.Step();
  scene.Place("block_c", 0.582, 0.0, 0.025);
  scene.m().set_sound(v1::SOUND_CLASS_DROP);
  scene.Step(5);
  const auto items = scene.Explain("LOC", 6);
  ASSERT_EQ(items.size(), 2u);
  EXPECT_EQ(items[0].kind(), v1::Evidence::KIND_DISPLACEMENT);
  EXPECT_EQ(items[0].text(), "block_c moved 8.2 cm at 0.5 s");
  EXPECT_NEAR(items[0].value(), 0.082, 1e-9);
  EXPECT_EQ(items[1].kind(), v1::Evidence::KIND_SOUND);
  EXPECT_EQ(items[1].text(), "drop sound at 0.6 s");
}

TEST(EvidenceTest, SmallMovesAndTheRobotsOwnAreTold) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.Step(5);
  scene.Place("block_a", 0.51, 0.01, 0.025);  // 1.4 cm: noise, not a move
  scene.Step(5);
  EXPECT_TRUE(scene.Explain("LOC", 5).empty());
  // Picked up (hidden while held) and put down 10 cm away.
  scene.Act(v1::ACTION_TYPE_PICK_UP, 4, "block_a");
  scene.Object("block_a").set_existence(v1::EXISTENCE_UNKNOWN);
  scene.Step(5);
  scene.Act(v1::ACTION_TYPE_PUT_DOWN, 5, "block_a");
  scene.Object("block_a").set_existence(v1::EXISTENCE_YES);
  scene.Place("block_a", 0.61, 0.01, 0.025);
  scene.Step(5);
  const auto items = scene.Explain("LOC", 15);
  ASSERT_EQ(items.size(), 1u);
  EXPECT_EQ(items[0].text(),
            "block_a moved 11.0 cm at 1.5 s (the robot acted on it)");
}

TEST(EvidenceTest, GripperSymptoms) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.m().set_gripper(v1::GRIPPER_STATE_CLOSED);
  scene.Act(v1::ACTION_TYPE_PICK_UP, 4, "block_a");
  scene.Step(3);
  // Lifting with nothing between the fingers.
  scene.Act(v1::ACTION_TYPE_PICK_UP, 5, "block_a");
  scene.Step(3);
  // Holding, then losing it.
  scene.m().set_gripper_force(40);
  scene.Act(v1::ACTION_TYPE_MOVE_TO_LOCATION, 3);
  scene.Step(3);
  scene.m().set_gripper_force(0.5);
  scene.Step(3);
  // A push that meets nothing.
  scene.Act(v1::ACTION_TYPE_PUSH, 4, "block_a");
  scene.Step(4);
  scene.Act(v1::ACTION_TYPE_PUSH, 5, "block_a");
  scene.Step(2);
  const auto items =
      OfKind(scene.Explain("DIS", -1), v1::Evidence::KIND_GRIPPER);
  ASSERT_EQ(items.size(), 3u);
  EXPECT_EQ(items[0].text(),
            "gripper closed on nothing at 0.3 s (pick_up of block_a)");
  EXPECT_EQ(items[1].text(),
            "gripper force lost while closed at 0.9 s (40.0 to 0.5)");
  EXPECT_EQ(items[2].text(),
            "push of block_a met no resistance (force 0.5) by 1.6 s");
}

// Put-down-on of `target` on `support` released at the scene's step, then
// seen on it with horizontal offset (dx, 0).
void PlaceOn(Scene& scene, const std::string& target,
             const std::string& support, double dx, bool seen = true) {
  scene.Object(target).set_existence(v1::EXISTENCE_UNKNOWN);
  scene.Act(v1::ACTION_TYPE_PUT_DOWN_ON, 3, target, support);
  scene.Step(2);
  scene.Act(v1::ACTION_TYPE_PUT_DOWN_ON, 4, target, support);
  scene.Step(3);
  scene.Act(v1::ACTION_TYPE_PUT_DOWN_ON, 5, target, support);
  scene.Step(3);
  scene.Act(v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT, 2, "block_x");
  if (!seen) return;
  v1::ObjectBelief& o = scene.Object(target);
  o.set_existence(v1::EXISTENCE_YES);
  o.set_on(support);
  o.mutable_offset()->set_x(dx);
  scene.Step(4);
}

TEST(EvidenceTest, PlacementWithItsOffset) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.Place("block_b", 0.6, 0.0, 0.025);
  scene.Step(10);
  PlaceOn(scene, "block_b", "block_a", 0.021);
  const auto items =
      OfKind(scene.Explain("SAFE", -1), v1::Evidence::KIND_PLACEMENT);
  ASSERT_EQ(items.size(), 1u);
  EXPECT_EQ(items[0].text(),
            "block_b placed on block_a 2.1 cm off centre at 1.2 s");
  EXPECT_EQ(items[0].step(), 12u);
  EXPECT_NEAR(items[0].value(), 0.021, 1e-9);
}

TEST(EvidenceTest, UnbPicksThePlacementWhoseOffsetMadeTheTowerFall) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.Place("block_b", 0.6, 0.0, 0.025);
  scene.Place("block_c", 0.7, 0.0, 0.025);
  scene.Step(10);
  PlaceOn(scene, "block_b", "block_a", 0.024);  // released at step 12
  scene.Step(100);
  PlaceOn(scene, "block_c", "block_b", 0.010);  // released at step 134
  scene.Step(5);
  const uint32_t onset = scene.step();
  scene.m().set_sound(v1::SOUND_CLASS_DROP);
  scene.Place("block_c", 0.8, 0.1, 0.025);
  scene.Object("block_c").set_on("");
  scene.Step(10);
  const auto items = scene.Explain("UNB", static_cast<int>(onset));
  const auto placements = OfKind(items, v1::Evidence::KIND_PLACEMENT);
  ASSERT_EQ(placements.size(), 1u);
  EXPECT_EQ(placements[0].step(), 12u);
  EXPECT_EQ(placements[0].object(), "block_b");
  EXPECT_EQ(OfKind(items, v1::Evidence::KIND_SOUND).size(), 1u);
  // Ordered by time: the placement long before the onset comes first.
  EXPECT_EQ(items[0].kind(), v1::Evidence::KIND_PLACEMENT);
  // Another cause does not get the placement.
  EXPECT_TRUE(OfKind(scene.Explain("LOC", static_cast<int>(onset)),
                     v1::Evidence::KIND_PLACEMENT)
                  .empty());
}

TEST(EvidenceTest, UnbWithoutAMeasuredOffsetPicksTheLatestPlacement) {
  Scene scene;
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.Place("block_b", 0.6, 0.0, 0.025);
  scene.Step(10);
  PlaceOn(scene, "block_b", "block_a", 0.03, /*seen=*/false);
  // It falls before the arm lets the camera see it on its support.
  const uint32_t onset = scene.step();
  v1::ObjectBelief& b = scene.Object("block_b");
  b.set_existence(v1::EXISTENCE_YES);
  b.set_on("");
  scene.Place("block_b", 0.6, 0.1, 0.025);
  scene.Step(5);
  const auto placements = OfKind(scene.Explain("UNB", static_cast<int>(onset)),
                                 v1::Evidence::KIND_PLACEMENT);
  ASSERT_EQ(placements.size(), 1u);
  EXPECT_EQ(placements[0].step(), 12u);
  EXPECT_THAT(placements[0].text(), HasSubstr("before its offset was seen"));
}

TEST(EvidenceTest, NotesComeFirstAndItemsAreBounded) {
  EvidenceOptions options;
  options.max_items = 3;
  Scene scene(options);
  for (int i = 0; i < 10; ++i) {
    scene.m().set_sound(v1::SOUND_CLASS_DROP);
    scene.Step(2);
  }
  v1::Evidence note;
  note.set_kind(v1::Evidence::KIND_ROBOT);
  note.set_text("the robot says so");
  note.set_t(1.0);
  scene.recorder().Note(note);
  const auto items = scene.Explain("LOC", 10);
  ASSERT_EQ(items.size(), 3u);
  EXPECT_EQ(items[0].text(), "the robot says so");
  // The other two are the drops nearest the onset (of two as near, the
  // earlier), by time.
  EXPECT_EQ(items[1].step(), 8u);
  EXPECT_EQ(items[2].step(), 10u);
}

TEST(EvidenceTest, MemoryStaysBoundedOverALongEpisode) {
  EvidenceOptions options;
  options.max_symptoms = 50;
  options.max_items = 1000;
  Scene scene(options);
  scene.Place("block_a", 0.5, 0.0, 0.025);
  scene.Place("block_b", 0.6, 0.0, 0.025);
  scene.Step(5);
  PlaceOn(scene, "block_b", "block_a", 0.02);
  // 100,000 steps, a drop every other one: 50,000 symptoms seen.
  for (int i = 0; i < 50'000; ++i) {
    scene.m().set_sound(v1::SOUND_CLASS_DROP);
    scene.Step(2);
  }
  const auto all = scene.Explain("SAFE", -1);
  EXPECT_EQ(all.size(), 50u);
  // The newest are kept, and so is the placement.
  EXPECT_EQ(OfKind(all, v1::Evidence::KIND_PLACEMENT).size(), 1u);
  EXPECT_EQ(all.back().step(), scene.step() - 2);
  const auto unb = scene.Explain("UNB", static_cast<int>(scene.step() - 4));
  EXPECT_EQ(OfKind(unb, v1::Evidence::KIND_PLACEMENT).size(), 1u);
}

TEST(EvidenceTest, GenericFeaturesDepartingNearTheOnset) {
  v1::FeatureSchema schema;
  schema.set_encoder("generic/v1");
  v1::FeatureSpec* temp = schema.add_features();
  temp->set_name("temperature");
  temp->set_kind(v1::FeatureSpec::KIND_CONTINUOUS);
  temp->set_mean(20);
  temp->set_scale(2);
  v1::FeatureSpec* flag = schema.add_features();
  flag->set_name("door=open");
  flag->set_kind(v1::FeatureSpec::KIND_INDICATOR);
  EvidenceRecorder recorder(schema, {"OK", "FAULT"});
  for (uint32_t step = 0; step < 40; ++step) {
    v1::Observation o;
    o.set_t(step * 0.5);
    o.mutable_generic();
    const float x[2] = {step >= 20 && step < 25 ? 5.5f : 0.1f, 1.0f};
    recorder.Observe(step, o, x, {});
  }
  const auto items = recorder.Explain("FAULT", 20);
  ASSERT_EQ(items.size(), 1u);
  EXPECT_EQ(items[0].kind(), v1::Evidence::KIND_FEATURE);
  EXPECT_EQ(items[0].object(), "temperature");
  EXPECT_EQ(items[0].step(), 20u);
  EXPECT_EQ(items[0].text(),
            "temperature departed to 31 (5.5 scales from its mean) at 10.0 s");
  // Far from the onset, nothing.
  EXPECT_TRUE(recorder.Explain("FAULT", 2).empty());
}

}  // namespace
}  // namespace wentwrong::evidence
