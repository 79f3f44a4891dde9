# recon report: the page's content, and the page opened in headless Chromium (needs node, the npm
# packages of pipeline/report/web and Debian's chromium: scripts/setup installs them).
recon_add_test(report_test SOURCES report_test.cc DEPS recon_e2e_support opencv_imgcodecs)
