#include "pipeline/config/config.h"

#include <gtest/gtest.h>

#include "pipeline/core/error.h"

namespace recon {
namespace {

struct FilterOpts {
  int kernel = 5;
  double threshold = 0.1;
  std::string mode = "replace";
  bool enabled = true;
  int threads = 0;
  std::vector<double> dist = {0, 0};
  void Describe(OptionVisitor& v) {
    v.Field("kernel", &kernel, Range(3, 15).Doc("window, px"));
    v.Field("threshold", &threshold, Range(0, 1));
    v.Field("mode", &mode, OneOf({"replace", "invalidate"}));
    v.Field("enabled", &enabled, Any());
    v.Field("threads", &threads, NotInKey(AtLeast(0)));
    v.Field("dist", &dist, Any());
  }
  void Check() const {
    if (kernel % 2 == 0) throw OptionError("kernel", "must be odd");
  }
};

std::string ErrorOf(ConfigLoader& loader, const std::string& yaml, const std::string& source = "my.yaml") {
  try {
    loader.ApplyText(yaml, source);
    loader.CheckAll();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

// A field renamed to carry its unit: the former name is accepted with a warning and stays in the key.
struct RenamedOpts {
  double turn_deg = 10;
  void Describe(OptionVisitor& v) { v.Field("turn_deg", &turn_deg, Range(0, 180).Doc("deg").RenamedFrom("turn")); }
  void Check() const { CheckSpecs(*this); }
};

struct OpenOpts {
  double ratio = 0.8;
  void Describe(OptionVisitor& v) { v.Field("ratio", &ratio, Range(0, 1).OpenMin().Doc("in (0, 1]")); }
  void Check() const { CheckSpecs(*this); }
};

TEST(ConfigTest, AnOpenBoundIsCheckedWhereTheRangeIsWritten) {
  OpenOpts o;
  ConfigLoader loader({MakeSection("s", "", &o)});
  const std::string e = ErrorOf(loader, "s:\n  ratio: 0\n");
  EXPECT_NE(e.find("my.yaml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("expected in (0, 1]"), std::string::npos) << e;
  EXPECT_EQ(ErrorOf(loader, "s:\n  ratio: 1\n"), "");
  o.ratio = 0;
  EXPECT_THROW(o.Check(), OptionError) << "Check() applies the same open bound to values set in code";
}

TEST(ConfigTest, ARetiredKeyIsIgnoredWithAWarningNamingTheLine) {
  RenamedOpts o;
  ConfigLoader loader({MakeSection("optimisation", "", &o)});
  loader.ApplyText("optimisation:\n  turn_deg: 5\n  threads: 4\n", "old.yaml");
  EXPECT_DOUBLE_EQ(o.turn_deg, 5);
  ASSERT_EQ(loader.warnings().size(), 1u);
  EXPECT_NE(loader.warnings()[0].find("old.yaml:3: optimisation.threads is no longer used"), std::string::npos)
      << loader.warnings()[0];
  EXPECT_NE(loader.warnings()[0].find("run.threads"), std::string::npos) << loader.warnings()[0];
  // Only that key: a misspelling of it, or the same key in another section, is still an error.
  EXPECT_NE(ErrorOf(loader, "optimisation:\n  thread: 4\n").find("unknown key 'optimisation.thread'"),
            std::string::npos);
  ConfigLoader other({MakeSection("s", "", &o)});
  EXPECT_NE(ErrorOf(other, "s:\n  threads: 4\n").find("unknown key 's.threads'"), std::string::npos);
}

TEST(ConfigTest, AFormerNameIsAcceptedWithAWarningNamingTheLine) {
  RenamedOpts o;
  ConfigLoader loader({MakeSection("s", "", &o)});
  loader.ApplyText("s:\n  turn: 20\n", "old.yaml");
  EXPECT_DOUBLE_EQ(o.turn_deg, 20);
  ASSERT_EQ(loader.warnings().size(), 1u);
  EXPECT_NE(loader.warnings()[0].find("old.yaml:2"), std::string::npos) << loader.warnings()[0];
  EXPECT_NE(loader.warnings()[0].find("s.turn is now called s.turn_deg"), std::string::npos) << loader.warnings()[0];
  EXPECT_EQ(loader.sources().at("s.turn_deg"), "old.yaml:2");
  // The new name: no warning.
  loader.ApplySet("s.turn_deg=30");
  EXPECT_DOUBLE_EQ(o.turn_deg, 30);
  EXPECT_EQ(loader.warnings().size(), 1u);
  // The range still applies under the former name.
  EXPECT_NE(ErrorOf(loader, "s:\n  turn: 200\n").find("s.turn_deg"), std::string::npos);
}

TEST(ConfigTest, BothNamesOfARenamedFieldAreAnError) {
  RenamedOpts o;
  ConfigLoader loader({MakeSection("s", "", &o)});
  const std::string e = ErrorOf(loader, "s:\n  turn_deg: 20\n  turn: 30\n");
  EXPECT_NE(e.find("my.yaml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("keep only turn_deg"), std::string::npos) << e;
}

TEST(ConfigTest, ARenamedFieldKeepsItsFormerNameInCacheKeys) {
  RenamedOpts o;
  EXPECT_EQ(CanonicalOf(o), "turn=10;") << "renaming a setting must not change the keys of cached results";
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }), std::vector<std::string>{"turn_deg"});
}

TEST(ConfigTest, AppliesValuesInLayers) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  loader.ApplyText("filter:\n  kernel: 7\n  mode: invalidate\n  dist: [0.5, -1]\n", "a.yaml");
  loader.ApplySet("filter.threshold=0.25");
  loader.ApplySet("filter.kernel=9");
  loader.CheckAll();
  EXPECT_EQ(opts.kernel, 9);
  EXPECT_DOUBLE_EQ(opts.threshold, 0.25);
  EXPECT_EQ(opts.mode, "invalidate");
  EXPECT_EQ(opts.dist, (std::vector<double>{0.5, -1}));
  EXPECT_EQ(loader.sources().at("filter.mode"), "a.yaml:3");
  EXPECT_EQ(loader.sources().at("filter.kernel"), "--set filter.kernel=9");
}

TEST(ConfigTest, UnknownKeyNamesFileLineAndSuggests) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  const std::string e = ErrorOf(loader, "filter:\n  kernal: 7\n");
  EXPECT_NE(e.find("my.yaml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("filter.kernal"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'kernel'"), std::string::npos) << e;
}

TEST(ConfigTest, UnknownSectionIsAnError) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  EXPECT_NE(ErrorOf(loader, "filtr:\n  kernel: 7\n").find("unknown section 'filtr'"), std::string::npos);
}

TEST(ConfigTest, OutOfRangeTypeAndChoiceErrors) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  const std::string range = ErrorOf(loader, "filter:\n  kernel: -3\n");
  EXPECT_NE(range.find("my.yaml:2: filter.kernel: value -3 is out of range: expected in [3, 15]"), std::string::npos)
      << range;
  EXPECT_NE(ErrorOf(loader, "filter:\n  kernel: abc\n").find("expected an integer"), std::string::npos);
  EXPECT_NE(ErrorOf(loader, "filter:\n  mode: blur\n").find("not one of: replace, invalidate"), std::string::npos);
  EXPECT_NE(ErrorOf(loader, "filter:\n  enabled: maybe\n").find("expected true or false"), std::string::npos);
  EXPECT_NE(ErrorOf(loader, "filter: [1, 2]\n").find("must be a map"), std::string::npos);
  EXPECT_NE(ErrorOf(loader, "filter:\n  kernel: [1\n").find("YAML syntax error"), std::string::npos);
}

TEST(ConfigTest, CheckErrorNamesWhereTheKeyWasSet) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  loader.ApplySet("filter.kernel=8");
  try {
    loader.CheckAll();
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("--set filter.kernel=8: filter.kernel: must be odd"), std::string::npos)
        << e.what();
  }
}

TEST(ConfigTest, CanonicalFormCoversInKeyFieldsOnly) {
  FilterOpts a, b;
  b.threads = 8;
  EXPECT_EQ(CanonicalOf(a), CanonicalOf(b));
  b.threshold = 0.1000001;
  EXPECT_NE(CanonicalOf(a), CanonicalOf(b));
  EXPECT_EQ(CanonicalOf(a), "kernel=5;threshold=0.10000000000000001;mode=\"replace\";enabled=true;dist=[0,0];");
}

TEST(ConfigTest, EmittedYamlReadsBackToTheSameValues) {
  FilterOpts opts;
  opts.kernel = 11;
  opts.mode = "invalidate";
  opts.dist = {1.5, 2};
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  FilterOpts again;
  ConfigLoader reader({MakeSection("filter", "doc", &again)});
  reader.ApplyText(loader.EmitYaml(), "emitted");
  EXPECT_EQ(CanonicalOf(again), CanonicalOf(opts));
}

TEST(ConfigTest, SetWithoutSectionIsAUsageError) {
  FilterOpts opts;
  ConfigLoader loader({MakeSection("filter", "doc", &opts)});
  EXPECT_THROW(loader.ApplySet("kernel=5"), ConfigError);
  EXPECT_THROW(loader.ApplySet("filter.kernel"), ConfigError);
}

}  // namespace
}  // namespace recon
