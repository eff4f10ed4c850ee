#include "common/flags.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace wentwrong {
namespace {

using ::testing::HasSubstr;

struct Values {
  std::string out = "out";
  int64_t seed = 1;
  double fraction = 0.8;
  bool verbose = false;
  std::map<std::string, std::string> params;
};

FlagSet MakeFlags(Values& v) {
  FlagSet flags("wentwrong test --out DIR");
  flags.AddString("out", &v.out, "output folder");
  flags.AddInt("seed", &v.seed, "random seed");
  flags.AddDouble("train-fraction", &v.fraction, "share of training episodes");
  flags.AddBool("verbose", &v.verbose, "say more");
  flags.AddKeyValues("param", &v.params, "engine hyper-parameter key=value");
  return flags;
}

TEST(FlagSetTest, DefaultsStayWithoutFlags) {
  Values v;
  FlagSet flags = MakeFlags(v);
  ASSERT_TRUE(flags.Parse({}).ok());
  EXPECT_EQ(v.out, "out");
  EXPECT_EQ(v.seed, 1);
  EXPECT_FALSE(flags.was_set("seed"));
}

TEST(FlagSetTest, ParsesBothForms) {
  Values v;
  FlagSet flags = MakeFlags(v);
  ASSERT_TRUE(
      flags
          .Parse({"--out", "dir", "--seed=7", "--train-fraction", "0.5",
                  "--verbose", "--param", "hidden=32", "--param=epochs=3"})
          .ok());
  EXPECT_EQ(v.out, "dir");
  EXPECT_EQ(v.seed, 7);
  EXPECT_DOUBLE_EQ(v.fraction, 0.5);
  EXPECT_TRUE(v.verbose);
  EXPECT_EQ(v.params.at("hidden"), "32");
  EXPECT_EQ(v.params.at("epochs"), "3");
  EXPECT_TRUE(flags.was_set("seed"));
}

TEST(FlagSetTest, NegatedBool) {
  Values v;
  v.verbose = true;
  FlagSet flags = MakeFlags(v);
  ASSERT_TRUE(flags.Parse({"--noverbose"}).ok());
  EXPECT_FALSE(v.verbose);
}

TEST(FlagSetTest, ErrorsNameTheFlag) {
  Values v;
  FlagSet flags = MakeFlags(v);
  EXPECT_THAT(std::string(flags.Parse({"--seeds", "3"}).message()),
              HasSubstr("unknown flag --seeds"));
  EXPECT_THAT(std::string(flags.Parse({"--seed", "x"}).message()),
              HasSubstr("--seed: \"x\" is not an integer"));
  EXPECT_THAT(std::string(flags.Parse({"--train-fraction", "nan"}).message()),
              HasSubstr("finite"));
  EXPECT_THAT(std::string(flags.Parse({"--out"}).message()),
              HasSubstr("--out needs a value"));
  EXPECT_THAT(std::string(flags.Parse({"--param", "novalue"}).message()),
              HasSubstr("key=value"));
  EXPECT_THAT(std::string(flags.Parse({"stray"}).message()),
              HasSubstr("unexpected argument \"stray\""));
}

TEST(FlagSetTest, RequiredFlagMustBeGiven) {
  Values v;
  FlagSet flags = MakeFlags(v);
  flags.Require("out");
  EXPECT_THAT(std::string(flags.Parse({"--seed", "2"}).message()),
              HasSubstr("missing required flag --out"));
  EXPECT_TRUE(flags.Parse({"--out", "x"}).ok());
}

TEST(FlagSetTest, HelpStopsParsingAndUsageListsDefaults) {
  Values v;
  FlagSet flags = MakeFlags(v);
  ASSERT_TRUE(flags.Parse({"--help", "--bogus"}).ok());
  EXPECT_TRUE(flags.help_requested());
  const std::string usage = flags.Usage();
  EXPECT_THAT(usage, HasSubstr("usage: wentwrong test --out DIR"));
  EXPECT_THAT(usage, HasSubstr("--seed"));
  EXPECT_THAT(usage, HasSubstr("default 1"));
}

}  // namespace
}  // namespace wentwrong
